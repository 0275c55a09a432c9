"""The output folder of a run.

    output_folder.py   output folders that are whole or absent, never a user's file
    run_files.py       a run's files: timeseries.csv (or .mat), summary.json, junit.xml
    plots.py           the PNG plots like the paper's figures

May import: scenario, engine.
"""
