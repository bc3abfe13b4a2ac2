"""MkDocs hook: publish the notes that live beside the code (rig/*.md, benchmarks/*.md,
sweeps/README.md) as pages of the site, read from where they are, so that there is one copy.

Each entry maps a file of the repository to its page path under the site. The notes contain no
relative Markdown links (kept so: mkdocs --strict would reject a link that does not resolve).
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

NOTES = {
    "rig/PROTOCOL.md": "rig/PROTOCOL.md",
    "rig/TRACKING.md": "rig/TRACKING.md",
    "rig/WEIGHTS.md": "rig/WEIGHTS.md",
    "benchmarks/README.md": "notes/benchmarks.md",
    "benchmarks/training.md": "notes/training.md",
    "benchmarks/lm_vs_adam.md": "notes/lm_vs_adam.md",
    "sweeps/README.md": "notes/sweeps.md",
}


def on_files(files, config):
    root = Path(config["config_file_path"]).parent
    for source, page in NOTES.items():
        files.append(File.generated(config, page, abs_src_path=str(root / source)))
    return files
