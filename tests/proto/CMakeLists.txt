palletdock_test(codec LIBS palletdock::proto)
palletdock_test(corpus LIBS palletdock::proto)
