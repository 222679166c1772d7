this is a text file, not an MJCF model
