# The regressors' output (SMPLer-X-like body and hands), no optimisation.
label: init-only
description: the SMPLer-X-like regressor output
kind: init_only
