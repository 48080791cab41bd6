# Turns a binary file into a C++ source defining `kEmbeddedHandModel` and its size.
# Usage: cmake -DINPUT=<file> -DOUTPUT=<file.cc> -P EmbedFile.cmake
file(READ "${INPUT}" hex HEX)
string(LENGTH "${hex}" hex_length)
math(EXPR size "${hex_length} / 2")
string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," bytes "${hex}")
string(REGEX REPLACE "((0x..,){32})" "\\1\n" bytes "${bytes}")
file(WRITE "${OUTPUT}"
  "// Generated from ${INPUT} by cmake/EmbedFile.cmake. Do not edit.\n"
  "#include \"embedded_hand.h\"\n\nnamespace toch {\n\n"
  "const unsigned char kEmbeddedHandModel[] = {\n${bytes}\n};\n"
  "const std::size_t kEmbeddedHandModelSize = ${size};\n\n}  // namespace toch\n")
