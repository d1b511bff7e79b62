"""The `salt` command, graph orchestration, bag player and output writer."""
