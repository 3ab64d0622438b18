"""The model specification (``model.md``), installed with the package as ``magnav_gym.docs`` so that the
citations in the code ("docs/model.md §...") resolve in a wheel install too."""
