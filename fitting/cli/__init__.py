"""fitting's sub-commands of the `jslew` command (`fit`, `closeloop`): `register` is
the entry point `fitting` of the group `jslew.commands`."""

from ._commands import register as register
