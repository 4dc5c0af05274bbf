"""The user layer: the command-line tool, case files, the case runner and its plots."""
