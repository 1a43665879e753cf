"""The experiment's real-time loop: plant I/O backends, the loop runner, the safety supervisor, logs.

Floors: :mod:`.plant` (the I/O interface) < backends (:mod:`.sim`,
:mod:`.comedi`) and :mod:`.supervisor` < :mod:`.runner` (the loop) < the CLI.
"""
