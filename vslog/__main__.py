from vslog.cli import entry

entry()
