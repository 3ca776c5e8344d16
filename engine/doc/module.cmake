# doc — positioned JSON documents and reflection-driven load/save (knows no scene): the reader every
# JSON file goes through (scenes, scripts, editor scripts, manifests), canonical save, schema print.
add_library(cu_doc STATIC
  engine/doc/doc_json.c
  engine/doc/doc_reflect.c)
cu_module_include(cu_doc engine/doc)
target_link_libraries(cu_doc PUBLIC cu_ecs cu_core m PRIVATE PkgConfig::CJSON)
