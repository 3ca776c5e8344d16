# Positioned JSON documents and reflection-driven load/save (knows no scene): the reader every
# hand-written file goes through (scenes, playthrough scripts), canonical save, schema print.
add_library(cu_doc OBJECT
  engine/doc/doc_json.c
  engine/doc/doc_reflect.c)
target_link_libraries(cu_doc PUBLIC PkgConfig::CJSON Threads::Threads m)
