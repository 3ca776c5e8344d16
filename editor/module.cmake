# editor — the cloud editor (issue 9): the GL-free core (document, undoable commands, picking,
# hot reload by cloud name) as cu_editor, and `cumulus edit` (app/cmd_edit.c) over the run-time
# renderer. Only the executable links cu_editor (nothing below reaches editor/).
add_library(cu_editor OBJECT
  editor/editor.c
  editor/edit_ops.c
  editor/pick.c)
target_link_libraries(cu_editor PUBLIC m)
cu_add_test(test_editor SOURCES tests/unit/test_editor.c $<TARGET_OBJECTS:cu_editor>
            LIBS cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 60)
