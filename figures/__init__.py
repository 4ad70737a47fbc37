"""The paper's figures and tables, one script each: ``python -m figures.<name>`` or ``python -m figures.make_all``.

Every script has ``main(out_dir=FIGURES_DIR) -> list[Path]`` that writes its files (PNG and PDF
figures, Markdown and CSV tables) into ``out_dir`` and returns their paths.
"""
