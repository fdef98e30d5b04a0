"""Enhancement in the console: the live preview of a frame through a filter chain, and a flight's saved chain."""
