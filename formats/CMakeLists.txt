# formats/: strict readers and writers of file formats. Throw FileError (path + reason).
panconvert_add_library(panconvert_formats
  SRCS
    file_error.h file_error.cc
  PUBLIC_LINK_LIBS
    panconvert_core
)
