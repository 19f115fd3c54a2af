"""The tree document and its store: the data model, the TOML file, its history, the write protocol, the pure edits."""
