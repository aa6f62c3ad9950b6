# SPDX-License-Identifier: Apache-2.0
# Writes OUT (a header defining CURVFLOW_GIT_REVISION) from `git describe` in SRC, touching it
# only when the revision changed, so a new commit re-stamps --version without a full rebuild.
execute_process(COMMAND git describe --always --dirty --abbrev=12
  WORKING_DIRECTORY ${SRC} OUTPUT_VARIABLE rev OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT rev)
  set(rev "unknown")
endif()
set(text "// Generated at build time by scripts/git-revision.cmake; do not edit.\n#pragma once\n#define CURVFLOW_GIT_REVISION \"${rev}\"\n")
if(EXISTS ${OUT})
  file(READ ${OUT} old)
endif()
if(NOT "${old}" STREQUAL "${text}")
  file(WRITE ${OUT} "${text}")
endif()
