# Tests of deploy/: multi-replica routing through a real nginx, the scripts (shellcheck) and the
# Kubernetes manifests (they parse, name what the deployment needs, and embed the same gateway
# configuration as the template renders).
add_test(NAME gateway_routes_each_session_to_its_replica
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/gateway_test.py
                 $<TARGET_FILE:ddm-server> $<TARGET_FILE:ddm>
                 ${PROJECT_SOURCE_DIR}/deploy/nginx/render_gateway.py
                 ${CMAKE_CURRENT_BINARY_DIR}/gateway)
set_tests_properties(gateway_routes_each_session_to_its_replica PROPERTIES TIMEOUT 600)

add_test(NAME shellcheck_scripts
         COMMAND shellcheck ${PROJECT_SOURCE_DIR}/deploy/install-deps.sh
                 ${PROJECT_SOURCE_DIR}/deploy/demo.sh ${PROJECT_SOURCE_DIR}/.ci/run
                 ${PROJECT_SOURCE_DIR}/deploy/fresh-debian-check.sh
                 ${PROJECT_SOURCE_DIR}/deploy/test-image.sh
                 ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzzers.sh)

add_test(NAME deploy_manifests_dockerfile_compose
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/manifests_test.py ${PROJECT_SOURCE_DIR}
                 $<TARGET_FILE:ddm-server> $<TARGET_FILE:ddm>)

# The manifests against the Kubernetes API's OpenAPI schemas (kubernetes-models from npm).
file(GLOB DDM_K8S_MANIFESTS ${PROJECT_SOURCE_DIR}/deploy/k8s/*.yaml)
add_test(NAME k8s_manifests_match_the_api_schemas
         COMMAND node ${CMAKE_CURRENT_SOURCE_DIR}/validate_k8s.js /opt/ddm-tools/k8s-schema
                 ${DDM_K8S_MANIFESTS})
