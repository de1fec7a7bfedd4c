# Injected with -DCMAKE_PROJECT_INCLUDE=... by tools/build_ws.sh, only for ROS 2 from PyPI wheels.
#
# Why: the wheels' exported <pkg>::<pkg>__rosidl_generator_py targets carry the wheel build
# host's include dirs (/opt/python/cp311-cp311/...), which do not exist here, and CMake's
# generate step fails with "includes non-existent path". After the project's CMakeLists has
# run, rewrite those paths on every imported target to this interpreter's include dir and
# numpy's. An apt ROS install does not need (and does not get) this file.

set(_HG_PY_INCLUDE "" CACHE PATH "Python include dir replacing the wheel build host's")
set(_HG_NUMPY_INCLUDE "" CACHE PATH "numpy include dir replacing the wheel build host's")

function(_hg_fix_wheel_include_dirs)
  get_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^/opt/python/cp[0-9]+-cp[0-9]+/include/python")
        set(_d "${_HG_PY_INCLUDE}")
        set(_changed TRUE)
      elseif(_d MATCHES "^/opt/python/cp[0-9]+-cp[0-9]+/.*numpy/_?core/include")
        set(_d "${_HG_NUMPY_INCLUDE}")
        set(_changed TRUE)
      endif()
      list(APPEND _new "${_d}")
    endforeach()
    if(_changed)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _hg_fix_wheel_include_dirs)
