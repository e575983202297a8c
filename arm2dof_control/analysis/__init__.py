"""Bag analysis: metrics on arrays, bag -> arrays, the paper's figures, the report and CLI.

``metrics`` and ``extract`` are pure (numpy); ``plots`` is the one matplotlib module;
``report.analyze(paths, out_dir, ...)`` and ``cli.analyze_main(argv)`` are the entry points.
"""
