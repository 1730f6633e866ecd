# The Fast DDS discovery server every pn4d pod and robot points at
# (`discovery_servers` in the config, --discovery-server on the clients):
# pod networks seldom carry multicast. `pn4d discovery` is the same image.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pn4d-discovery
  labels: {app: pn4d-discovery, app.kubernetes.io/part-of: pn4d}
spec:
  replicas: 1
  selector:
    matchLabels: {app: pn4d-discovery}
  template:
    metadata:
      labels: {app: pn4d-discovery}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: discovery
          image: pn4d:latest
          imagePullPolicy: IfNotPresent
          command: ["pn4d"]
          args: ["discovery", "--id", "0", "--listen", "0.0.0.0:11811"]
          ports:
            - {name: discovery, containerPort: 11811, protocol: UDP}
          resources:
            requests: {cpu: 100m, memory: 64Mi}
            limits: {memory: 256Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
---
apiVersion: v1
kind: Service
metadata:
  name: pn4d-discovery
  labels: {app.kubernetes.io/part-of: pn4d}
spec:
  selector: {app: pn4d-discovery}
  ports:
    - {name: discovery, port: 11811, targetPort: 11811, protocol: UDP}
