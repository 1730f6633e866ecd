# serve_config_for_qos QOS FILE (sourced by scripts/perf-batching.sh,
# perf-overhead.sh and perf-reliability.sh): writes to FILE the pn4d-serve
# config to run for the QoS variant QOS: "pn4d" is config/serve.textproto as
# it is; "nackN" is the same with labels_qos.nack_suppression_us N (nack0:
# Fast DDS's own timing, docs/topics.md "Reliability timing"); "shm" is the
# same on the pn4d_shm participant profile (a client on the service's host
# over shared memory alone; its clients take serve_qos_client_args). Run
# from the repository root. Returns 2, with a message, for another QOS or a
# config without the line the variant sets.
serve_config_for_qos() {
  local qos="$1" file="$2"
  case $qos in
    pn4d) cp config/serve.textproto "$file" ;;
    shm)
      sed 's/^dds_participant_profile: .*/dds_participant_profile: "pn4d_shm"/' config/serve.textproto >"$file"
      grep -q '^dds_participant_profile: "pn4d_shm"' "$file" || {
        echo "serve_config_for_qos: no dds_participant_profile line in config/serve.textproto to set" >&2
        return 2
      }
      ;;
    nack[0-9]*)
      sed -E "s/^(labels_qos \{.*)\}/\1nack_suppression_us: ${qos#nack} }/" config/serve.textproto >"$file"
      grep -q "nack_suppression_us: ${qos#nack} }" "$file" || {
        echo "serve_config_for_qos: no labels_qos line in config/serve.textproto to set" >&2
        return 2
      }
      ;;
    *)
      echo "serve_config_for_qos: QOS '$qos' is none of pn4d, nackN, shm" >&2
      return 2
      ;;
  esac
}

# serve_qos_client_args QOS: the client flags (pn4d loadgen, replay) that
# go with the QoS variant QOS, one a line: the pn4d_shm profile for "shm",
# nothing for the others (the clients' default transports).
serve_qos_client_args() {
  if [ "$1" = shm ]; then printf '%s\n' --dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_shm; fi
}
