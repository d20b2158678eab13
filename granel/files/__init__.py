"""granel's files and other programs': the run file (:mod:`~granel.files.runfile`), the fields file
(:mod:`~granel.files.fields`), checking and salvage (:mod:`~granel.files.check`), opening damaged HDF5
safely (:mod:`~granel.files.hdf5_safety`), atomic publishing (:mod:`~granel.files.publish`), importers of
LAMMPS and LIGGGHTS dumps (:mod:`~granel.files.importers`) and exporters for ParaView and OVITO
(:mod:`~granel.files.exporters`)."""
