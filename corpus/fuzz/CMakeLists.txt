# libFuzzer harness of the recipe parser (docs/fuzzing.md): links
# panconvert_corpus_fuzz, the corpus sources compiled again with coverage
# instrumentation, over the regular readers and formats libraries.
panconvert_add_fuzz_library(panconvert_corpus)
panconvert_add_fuzzer(recipe panconvert_corpus)
