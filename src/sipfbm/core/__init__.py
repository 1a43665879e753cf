"""What every part of sipfbm uses: the state order, the parameters, errors, stop codes, checks, safe files."""
