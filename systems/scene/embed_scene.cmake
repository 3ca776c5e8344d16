# embed_scene.cmake — turns a scene file into a C array (cmake -P; run by systems/scene/module.cmake).
# Usage: cmake -DIN=file.json -DOUT=file.c -DSYMBOL=name -P embed_scene.cmake
# Why bytes, not a string literal: no escaping rules to get wrong and no compiler limit on the
# length of a literal. The array ends with a NUL so the text can be used as a C string.
file(READ "${IN}" hex HEX)
string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," hex "${hex}")
string(REGEX REPLACE "((0x..,){24})" "\\1\n" hex "${hex}")
file(WRITE "${OUT}.tmp"
  "/* Generated from ${IN} by systems/scene/embed_scene.cmake; do not edit. */\n"
  "const char ${SYMBOL}[] = {\n${hex}0x00};\n")
configure_file("${OUT}.tmp" "${OUT}" COPYONLY)
file(REMOVE "${OUT}.tmp")
