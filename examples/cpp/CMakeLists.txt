# The C++ example, built against the installed wheel's C package:
#   cmake -S examples/cpp -B build \
#         -DCMAKE_PREFIX_PATH="$(python -c 'import pneuctl; print(pneuctl.get_cmake_dir())')"
#   cmake --build build
cmake_minimum_required(VERSION 3.16)
project(pneuctl_cpp_example LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(pneuctl 0.1 CONFIG REQUIRED)

add_executable(update_loop update_loop.cpp)
target_include_directories(update_loop PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(update_loop PRIVATE pneuctl::pneuctl)
# The start state is computed here, as Python computes it: unfused.
target_compile_options(update_loop PRIVATE -Wall -Wextra -Werror -ffp-contract=off)

# The same program on the static library (no runtime dependency on libpneuctl.so).
add_executable(update_loop_static update_loop.cpp)
target_include_directories(update_loop_static PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(update_loop_static PRIVATE pneuctl::pneuctl_static)
target_compile_options(update_loop_static PRIVATE -Wall -Wextra -Werror -ffp-contract=off)
