"""Lab media made by the DEM: simulated bench trials rendered as lab folders.

A pipeline across the layers (DEM -> records -> camera -> lab folder): ``kgsim.experiments``
simulates the trials and hands back records (``kgvision.records``) with plain arrays
(centroid paths, orientations, pile silhouettes); ``kgvision.synth`` renders them as the lab's
media. ``from_dem`` writes a DEM lab at a known parameter set (``kg synth --from-dem``),
``hidden`` a lab made with an effect the baseline model lacks (``kg synth --hidden``).
"""
