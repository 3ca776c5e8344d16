# editor — the cloud editor (docs/editor.md). cu_editor is the GL-free core: the document, undoable
# commands, picking, hot reload by cloud name, the input controller, the reflection-generated
# panel, the overlay draw list and the input-script parser — all tested headless, and built in
# every configuration. cu_editor_gl (CUMULUS_EDITOR) is the two files that touch GL/GLFW
# (gl_overlay.c, glfw_input.c); the window itself is app/cmd_edit.c. Only the executable links
# them (nothing below reaches editor/).
add_library(cu_editor STATIC
  editor/editor.c
  editor/edit_ops.c
  editor/field_ops.c
  editor/pick.c
  editor/panel.c
  editor/controller.c
  editor/overlay.c
  editor/input_script.c)
cu_module_include(cu_editor editor)
target_link_libraries(cu_editor PUBLIC cu_scene cu_core m PRIVATE cu_doc PkgConfig::STB)
if(NOT CUMULUS_EDITOR)
  return()
endif()
add_library(cu_editor_gl STATIC
  editor/gl_overlay.c
  editor/glfw_input.c)
target_link_libraries(cu_editor_gl PUBLIC cu_editor PkgConfig::GLFW PRIVATE cu_core PkgConfig::EPOXY)
cu_add_test(test_editor SOURCES tests/unit/test_editor.c LIBS cu_editor PkgConfig::CJSON PkgConfig::STB TIMEOUT 60)
cu_add_test(test_editor_fields SOURCES tests/unit/test_editor_fields.c LIBS cu_editor TIMEOUT 60)
if(CUMULUS_TESTS)
  # The window under Xvfb: a scripted select → drag → undo → redo → Ctrl+S, and the same drag
  # through real X events (xdotool); tests/editor/check_drag.py recomputes where the cloud must be.
  # The rebake test's gestures re-bake the edited cloud in place (cmd_edit.c source_apply).
  find_program(CU_XVFB_RUN xvfb-run)
  find_program(CU_XDOTOOL xdotool)
  find_program(CU_PYTHON3 python3)
  # One window test: `sh tests/editor/SCRIPT cumulus SRCDIR WORKDIR` under Xvfb.
  function(cu_editor_xvfb_test name script timeout)
    add_test(NAME ${name}
             COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/${script}
                     $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/${name}
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(${name} PROPERTIES LABELS "gfx;editor" TIMEOUT ${timeout})
  endfunction()
  if(CU_XVFB_RUN AND CU_PYTHON3)
    cu_editor_xvfb_test(test_editor_script_xvfb run_script.sh 180)
    cu_editor_xvfb_test(test_editor_rebake_xvfb run_rebake.sh 180)
    # Typing values into the panel (and scrolling it) in the window; the scene file rewritten from
    # outside while the editor runs (hot reload keeps the undo history of the other cloud).
    cu_editor_xvfb_test(test_editor_panel_type_xvfb run_panel_type.sh 180)
    cu_editor_xvfb_test(test_editor_reload_xvfb run_reload.sh 240)
    # Ctrl+D then R on the copy, in place (reload adds it, cu_clouds_edit turns it): the copy must
    # be drawn where the saved scene puts it (tests/editor/check_drawn.py against a screenshot
    # taken before the duplicate existed).
    cu_editor_xvfb_test(test_editor_dup_rotate_xvfb run_dup_rotate.sh 180)
    # [ and ] move the time of day; Ctrl+S saves it as sun.time (docs/time_of_day.md)
    cu_editor_xvfb_test(test_editor_time_xvfb run_time_of_day.sh 180)
    if(CU_XDOTOOL)
      cu_editor_xvfb_test(test_editor_xdotool_xvfb xdotool_drag.sh 180)
    endif()
  endif()
endif()
