"""The workbench's default plugins, installed as `workbench_plugins`.

Each module here is a plugin registered through an entry point in the group "workbench",
exactly as a third-party plugin is.
"""
