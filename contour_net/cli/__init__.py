"""``contour-net VERB``: the command line. It parses and prints; the work is done below."""
