"""emoreact's command-line interface: thin wrappers that parse options, load config, call
:mod:`emoreact.pipeline`, show progress and write artefacts."""
