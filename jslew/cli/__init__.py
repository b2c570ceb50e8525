"""The `jslew` command line, the top of the house: one module a group of sub-commands
(`simulate`/`modes`/`paper`, `era`/`table3`, `sweep`, `import`), the options they
share, and the entry-point group `jslew.commands` through which packages built on
jslew (fitting: `fit`, `closeloop`) add theirs."""

from ._main import main as main
