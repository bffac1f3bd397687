"""Flight-log analysis: the summary numbers and the paper-style figures, from any flight log."""
