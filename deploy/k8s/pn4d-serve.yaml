# pn4d-serve as one replica (docs/deploy.md): a Deployment, its config from
# the pn4d-serve-config ConfigMap (pn4d-config.yaml), discovery through
# pn4d-discovery (pn4d-discovery.yaml), probes on /readyz and /healthz, and
# a Service for Prometheus. For several replicas sharing the streams, use
# pn4d-fleet.yaml instead.
#   kubectl apply -f deploy/k8s/pn4d-config.yaml -f deploy/k8s/pn4d-discovery.yaml \
#     -f deploy/k8s/pn4d-serve.yaml
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pn4d-serve
  labels: {app: pn4d-serve, app.kubernetes.io/part-of: pn4d}
spec:
  replicas: 1
  selector:
    matchLabels: {app: pn4d-serve}
  template:
    metadata:
      labels: {app: pn4d-serve}
    spec:
      # > drain_timeout_ms (5 s): SIGTERM stops intake, drains, tells every
      # stream, publishes final telemetry and exits 0.
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: pn4d-serve
          image: pn4d:latest
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/pn4d/serve.textproto"]
          ports:
            - {name: metrics, containerPort: 9464, protocol: TCP}
          readinessProbe:
            httpGet: {path: /readyz, port: metrics}
            periodSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: metrics}
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          resources:
            # pn4d-config.yaml shows the formula: 1.6 GiB for its config.
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 2Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: config, mountPath: /etc/pn4d, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: config
          configMap: {name: pn4d-serve-config}
        - name: tmp
          emptyDir: {sizeLimit: 64Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: pn4d-serve-metrics
  labels: {app: pn4d-serve, app.kubernetes.io/part-of: pn4d}
  annotations:
    prometheus.io/scrape: "true"
    prometheus.io/port: "9464"
    prometheus.io/path: /metrics
spec:
  selector: {app: pn4d-serve}
  ports:
    - {name: metrics, port: 9464, targetPort: metrics, protocol: TCP}
