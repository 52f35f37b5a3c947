"""Repository tooling, not part of the library's API: paths of the repository, tables, the notebook runner."""
