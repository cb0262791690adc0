palletdock_library(estimator DEPS palletdock::model)
