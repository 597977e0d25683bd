"""Replay and analysis of recorded gra-sil runs (MCAP bags and monolithic ``.npz`` runs).

* :mod:`gra_analysis.runs` loads either kind of file into one :class:`~gra_analysis.runs.Run`;
* :mod:`gra_analysis.metrics` computes the figures of merit of the paper's Section 5;
* :mod:`gra_analysis.figures` draws the Section 5 figure types, one PNG per type and scenario;
* :mod:`gra_analysis.report` writes the Markdown/JSON/CSV report of one scenario;
* :mod:`gra_analysis.replay` groups runs by scenario and drives the above (``gra-sil replay``);
* :mod:`gra_analysis.play` republishes a bag onto a live ROS graph (``gra-sil play``).

Only :mod:`gra_analysis.play` imports rclpy, and only when it runs.
"""
