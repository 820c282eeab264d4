"""Whole mocap libraries: retarget and validate every clip on a Dask cluster.

- :mod:`~fpca_robot.batch.options`: the options of a batch, their digest, the error type;
- :mod:`~fpca_robot.batch.robot_bundle`: a robot description as bytes (TOML and MJCF), so
  workers need no shared file system;
- :mod:`~fpca_robot.batch.task`: one clip, from its bytes to a result record;
- :mod:`~fpca_robot.batch.store`: the SQLite table ``runs`` the client writes;
- :mod:`~fpca_robot.batch.executor`: the Dask client (a local cluster or an existing one);
- :mod:`~fpca_robot.batch.runner`: the batch itself, resumable;
- :mod:`~fpca_robot.batch.report_data` and :mod:`~fpca_robot.batch.report_html`: the
  HTML report of a results database.
"""
