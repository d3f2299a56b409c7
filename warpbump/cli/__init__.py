"""The `warpbump` command line (`main`)."""
