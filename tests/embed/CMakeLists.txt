# The example game (docs/embedding.md): a separate CMake project that finds the installed cumulus package
# (find_package(cumulus) → cumulus::cumulus) and uses only <cumulus/cumulus.h> and system libraries.
# Configured, built and run by the ctest test_embed (systems/api/test_embed.cmake) against an install
# into a temporary prefix:
#   cmake -S tests/embed -B build-embed -DCMAKE_PREFIX_PATH=<prefix> && cmake --build build-embed
cmake_minimum_required(VERSION 3.20)
project(cumulus_embed_example LANGUAGES C)
set(CMAKE_C_STANDARD 11)
find_package(cumulus 0.1 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(EMBED_GL REQUIRED IMPORTED_TARGET egl epoxy stb)
add_executable(embed_game main.c)
target_compile_options(embed_game PRIVATE -Wall -Wextra)
target_link_libraries(embed_game PRIVATE cumulus::cumulus PkgConfig::EMBED_GL m)
