"""Griffe extension for the API reference: ``from ._x import y as y`` marks ``y`` as public.

softwrist's packages re-export their public names this way (the equinox convention) instead of
listing them in ``__all__``; griffe treats imported names as private unless told otherwise.
"""

from __future__ import annotations

import ast
from pathlib import Path

import griffe


class RedundantAliasPublic(griffe.Extension):
    def on_module_members(self, *, mod: griffe.Module, **kwargs) -> None:
        path = mod.filepath
        if not isinstance(path, Path) or path.suffix != ".py":
            return
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ImportFrom | ast.Import):
                for name in node.names:
                    if name.asname is not None and name.asname == name.name:
                        member = mod.members.get(name.asname)
                        if member is not None:
                            member.public = True
