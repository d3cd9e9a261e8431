# Runs one shipped scene to its own run.end and requires `stable: true` and
# an exact mass budget (soak run --json).  -DCLI= -DSCENE= -DOUT=
execute_process(COMMAND ${CLI} run ${SCENE} --out ${OUT} --json
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "soak run ${SCENE} exited ${rc}:\n${err}\n${out}")
endif()
string(JSON stable GET "${out}" stable)
string(JSON steps GET "${out}" steps)
string(JSON retried GET "${out}" retried_steps)
string(JSON redos GET "${out}" step_redos)
string(JSON sim GET "${out}" sim_time)
string(JSON drift GET "${out}" mass relative_drift)
string(JSON capped GET "${out}" not_converged_steps)
message(STATUS "${SCENE}: stable ${stable}, ${steps} steps to t = ${sim} s, ${retried} steps redone (${redos} redos), "
               "${capped} capped density solves, mass drift ${drift}")
if(NOT stable)
  message(FATAL_ERROR "not stable:\n${out}")
endif()
if(drift GREATER 1e-9 OR drift LESS -1e-9)
  message(FATAL_ERROR "the mass budget does not close: relative drift ${drift}")
endif()
