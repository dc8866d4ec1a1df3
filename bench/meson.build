# bench added below
