"""gesturecli: incremental learning of gestures by imitation.

An implementation of Calinon & Billard, *Incremental Learning of Gestures by
Imitation in a Humanoid Robot* (HRI 2007): demonstrations are projected into a
PCA latent space, encoded in a Gaussian mixture model (GMM) of time and latent
posture, refined by incremental EM without keeping past demonstrations, and
reproduced by Gaussian mixture regression (GMR).

The package is importable without the command line::

    from gesturecli import model, recognition, storage
    demos = [storage.read_demonstration(p) for p in paths]
    m = recognition.calibrated(model.fit_model(demos))  # with its recognition threshold
    storage.write_model(m, "wave.h5")

Every dependency is required; the heavy ones (h5py, scipy, rosbags, matplotlib,
pybullet) are imported only by the modules, or inside the functions, that need
them, so that importing the package and starting the command line stay fast.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
