#pragma once

// Small text helpers shared by every report and message: counts with the
// right plural ("1 shard", "3 shards"), durations with two decimals, and the
// nearest valid word to a typo (command line suggestions).

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

// "shard" -> "shards" (the units of this project are regular nouns).
std::string Plural(std::string_view singular);

// "1 shard", "0 shards", "3 shards".
std::string CountOf(uint64_t n, std::string_view singular);

// "0.27 s", "12.50 s".
std::string Seconds(double seconds);

// Levenshtein distance (insertions, deletions, substitutions; bytes). Stops
// early and returns a value > `bound` once the distance must exceed `bound`.
size_t EditDistance(std::string_view a,
                    std::string_view b,
                    size_t bound = static_cast<size_t>(-1));

// The candidate closest to `word` by EditDistance, when it is close enough to
// be a plausible typo (at most a third of the longer word's length, at least
// 1 edit, or `word` is a prefix of it); "" otherwise. Ties go to the first.
std::string NearestWord(std::string_view word,
                        const std::vector<std::string>& candidates);

// Up to `max_count` of `candidates` nearest to `word`, for "did you mean"
// messages over many candidates (sample keys): fewest edits first, then
// longest common prefix (keys that share a long prefix with a typo are
// usually what was meant), then candidate order. Candidates further than half
// of max(|word|, |candidate|) edits away are left out unless they start with
// at least half of `word`.
std::vector<std::string> NearestStrings(
    const std::vector<std::string>& candidates,
    std::string_view word,
    size_t max_count = 5);

}  // namespace panconvert
