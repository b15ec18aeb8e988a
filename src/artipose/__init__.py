"""artipose: 3-D shape and pose of articulated objects from monocular video.

Stage 2 of the method (thesis ch. 3-5) estimates the link lengths and joint
angles of a chain of rigid links together, as a guaranteed region (guided
ellipsoids, :mod:`artipose.setmember`) or as Gaussian hypotheses
(:mod:`artipose.ekf`, the baseline).
"""

__version__ = "0.1.0"
