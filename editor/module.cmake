# editor — the cloud editor (issue 9). cu_editor is the GL-free core: the document, undoable
# commands, picking, hot reload by cloud name, the input controller, the reflection-generated
# panel, the overlay draw list and the input-script parser — all tested headless. The window
# (app/cmd_edit.c) and the two files that touch GL/GLFW (gl_overlay.c, glfw_input.c) go into the
# executable. Only the executable links cu_editor (nothing below reaches editor/).
add_library(cu_editor OBJECT
  editor/editor.c
  editor/edit_ops.c
  editor/pick.c
  editor/panel.c
  editor/controller.c
  editor/overlay.c
  editor/input_script.c)
target_link_libraries(cu_editor PUBLIC PkgConfig::CJSON PkgConfig::STB m)
list(APPEND CU_APP_SOURCES app/cmd_edit.c editor/gl_overlay.c editor/glfw_input.c)
cu_add_test(test_editor SOURCES tests/unit/test_editor.c $<TARGET_OBJECTS:cu_editor>
            LIBS cu_scene cu_ecs PkgConfig::CJSON PkgConfig::STB TIMEOUT 60)
if(CUMULUS_TESTS)
  # The window under Xvfb: a scripted select → drag → undo → redo → Ctrl+S, and the same drag
  # through real X events (xdotool); tests/editor/check_drag.py recomputes where the cloud must be.
  # The rebake test's gestures re-bake the edited cloud in place (cmd_edit.c source_apply).
  find_program(CU_XVFB_RUN xvfb-run)
  find_program(CU_XDOTOOL xdotool)
  find_program(CU_PYTHON3 python3)
  if(CU_XVFB_RUN AND CU_PYTHON3)
    add_test(NAME test_editor_script_xvfb
             COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/run_script.sh
                     $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/editor_script
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_editor_script_xvfb PROPERTIES LABELS "gfx;editor" TIMEOUT 180)
    add_test(NAME test_editor_rebake_xvfb
             COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/run_rebake.sh
                     $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/editor_rebake
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_editor_rebake_xvfb PROPERTIES LABELS "gfx;editor" TIMEOUT 180)
    # Typing values into the panel (and scrolling it) in the window; the scene file rewritten from
    # outside while the editor runs (hot reload keeps the undo history of the other cloud).
    add_test(NAME test_editor_panel_type_xvfb
             COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/run_panel_type.sh
                     $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/editor_panel_type
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_editor_panel_type_xvfb PROPERTIES LABELS "gfx;editor" TIMEOUT 180)
    add_test(NAME test_editor_reload_xvfb
             COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/run_reload.sh
                     $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/editor_reload
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_editor_reload_xvfb PROPERTIES LABELS "gfx;editor" TIMEOUT 240)
    # Ctrl+D then R on the copy, in place (reload adds it, cu_clouds_edit turns it): the copy must
    # be drawn where the saved scene puts it (tests/editor/check_drawn.py against a screenshot
    # taken before the duplicate existed).
    add_test(NAME test_editor_dup_rotate_xvfb
             COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/run_dup_rotate.sh
                     $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/editor_dup_rotate
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_editor_dup_rotate_xvfb PROPERTIES LABELS "gfx;editor" TIMEOUT 180)
    if(CU_XDOTOOL)
      add_test(NAME test_editor_xdotool_xvfb
               COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1280x800x24" sh ${CMAKE_SOURCE_DIR}/tests/editor/xdotool_drag.sh
                       $<TARGET_FILE:cumulus> ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test-tmp/editor_xdotool
               WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
      set_tests_properties(test_editor_xdotool_xvfb PROPERTIES LABELS "gfx;editor" TIMEOUT 180)
    endif()
  endif()
endif()
