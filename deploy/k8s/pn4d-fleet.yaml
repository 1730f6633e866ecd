# pn4d-serve as a fleet of N replicas sharing the streams
# (docs/design/fleet.md, docs/deploy.md): a StatefulSet whose pod names
# (pn4d-fleet-0, -1, ...: the ordinal) are the replica ids, so a restarted
# pod comes back as the same replica. Same ConfigMap and discovery server
# as the single replica; a headless Service names the pods, another serves
# every replica's /metrics to Prometheus.
#   kubectl apply -f deploy/k8s/pn4d-config.yaml -f deploy/k8s/pn4d-discovery.yaml \
#     -f deploy/k8s/pn4d-fleet.yaml
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: pn4d-fleet
  labels: {app: pn4d-fleet, app.kubernetes.io/part-of: pn4d}
spec:
  serviceName: pn4d-fleet
  replicas: 3
  # Replicas join and leave the membership on their own; the fleet settles
  # (fleet.settle_ms), so they need not start one by one.
  podManagementPolicy: Parallel
  updateStrategy:
    type: RollingUpdate
  selector:
    matchLabels: {app: pn4d-fleet}
  template:
    metadata:
      labels: {app: pn4d-fleet}
    spec:
      # SIGTERM: the replica leaves the set, hands its streams over with
      # their state (handover grace + timeout), then drains (5 s).
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: pn4d-serve
          image: pn4d:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
          args: ["--config", "/etc/pn4d/serve.textproto", "--replica", "$(POD_NAME)"]
          ports:
            - {name: metrics, containerPort: 9464, protocol: TCP}
          readinessProbe:
            # Ready once settled into the membership.
            httpGet: {path: /readyz, port: metrics}
            periodSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: metrics}
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          resources:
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
  name: pn4d-fleet
  labels: {app: pn4d-fleet, app.kubernetes.io/part-of: pn4d}
spec:
  clusterIP: None
  selector: {app: pn4d-fleet}
  ports:
    - {name: metrics, port: 9464, targetPort: metrics, protocol: TCP}
---
apiVersion: v1
kind: Service
metadata:
  name: pn4d-fleet-metrics
  labels: {app: pn4d-fleet, app.kubernetes.io/part-of: pn4d}
  annotations:
    prometheus.io/scrape: "true"
    prometheus.io/port: "9464"
    prometheus.io/path: /metrics
spec:
  selector: {app: pn4d-fleet}
  ports:
    - {name: metrics, port: 9464, targetPort: metrics, protocol: TCP}
