# pn4d-serve as a Kubernetes Deployment. DDS discovery uses the pod network
# (UDPv4, pn4d_default profile); robots on the same network reach it by
# multicast discovery, or point both sides at a Fast DDS discovery server.
# The config comes from a ConfigMap made from config/serve.textproto; its
# model paths (models/synth4d_small_{online,offline}.pn4d) are relative to
# the image's /opt/pn4d, where docker/Dockerfile copies models/.
#   kubectl create configmap pn4d-serve-config --from-file=serve.textproto=config/serve.textproto
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pn4d-serve
  labels: {app: pn4d-serve}
spec:
  replicas: 1
  selector:
    matchLabels: {app: pn4d-serve}
  template:
    metadata:
      labels: {app: pn4d-serve}
    spec:
      terminationGracePeriodSeconds: 15   # > drain_timeout_ms: SIGTERM drains, then exit 0
      containers:
        - name: pn4d-serve
          image: pn4d:latest
          args: ["--config", "/etc/pn4d/serve.textproto"]
          resources:
            # Budget: max_sessions x MaxBytesPerStream (logged at start) + model.
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "4", memory: 4Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/pn4d}
            - {name: dshm, mountPath: /dev/shm}
      volumes:
        - name: config
          configMap: {name: pn4d-serve-config}
        - name: dshm
          emptyDir: {medium: Memory, sizeLimit: 256Mi}
