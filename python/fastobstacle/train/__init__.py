"""Training code for the models the package ships (extra ``train``: PyTorch). Never imported by the
library at run time, nor by the tests."""
