"""artipose: 3-D shape and pose of articulated objects from monocular video.

The two stages of the method it implements, and their combination:

* stage 1 (thesis ch. 2, :mod:`artipose.rough`, :func:`artipose.track.run_track`): a
  23-DOF hand tracked through a silhouette sequence by rendering candidate poses and
  keeping several hypotheses over time (beam search);
* stage 2 (thesis ch. 3-5): the link lengths and joint angles of a chain of rigid links
  estimated together, as a guaranteed region (guided ellipsoids,
  :mod:`artipose.setmember`) or as Gaussian hypotheses (:mod:`artipose.ekf`, the
  baseline); :func:`artipose.lift.lift` runs it on other detectors' 2-D keypoints;
* the combined system (:func:`artipose.pipeline.run_pipeline`): stage 1's
  correspondences bound each finger's phalanx lengths and angles in stage 2.

The ``artipose`` command (:mod:`artipose.cli`) runs each of them on files.
"""

__version__ = "0.1.0"
