"""The command line's face, one module per command: its typer options and help, the parameter
objects its options become, what it prints and its exit code. ``cli.py`` assembles them into the
``fleetctl`` app; the layers below (flight, preflight, analysis, sim, sitl) do the work.

Each command imports the layers that do its work when it runs (pymavlink, matplotlib, the
preflight checks), so that ``fleetctl --help`` and every other command start as fast as before.
"""
