# The sticky front door: HAProxy with deploy/haproxy.cfg (from the ConfigMap). Two of them agree on
# every cookie (a hash of the replica's address with dynamic-cookie-key), so either may take a request.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ism-front
  labels:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: front
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: ism-gi
      app.kubernetes.io/component: front
  template:
    metadata:
      labels:
        app.kubernetes.io/name: ism-gi
        app.kubernetes.io/component: front
    spec:
      enableServiceLinks: false  # as the replicas' (ism.yaml): no ISM_PORT=tcp://... from the Service "ism"
      securityContext:
        runAsNonRoot: true
        runAsUser: 99   # the haproxy image's user "haproxy"
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: haproxy
          image: haproxy:2.6
          imagePullPolicy: IfNotPresent
          command: ["haproxy", "-W", "-db", "-f", "/usr/local/etc/haproxy/haproxy.cfg"]
          env:
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            - name: ISM_FRONT
              value: ":8080"
            - name: ISM_STATS
              value: ":8404"
            # HAProxy's resolver uses no search domains: the full name (cluster domain cluster.local).
            - name: ISM_REPLICAS_DNS
              value: ism-replicas.$(POD_NAMESPACE).svc.cluster.local:8000
          ports:
            - name: http
              containerPort: 8080
            - name: stats
              containerPort: 8404
          readinessProbe:
            httpGet:
              path: /healthz
              port: stats
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: stats
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: 100m
              memory: 64Mi
            limits:
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /usr/local/etc/haproxy
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: haproxy-config
---
# The demo's address inside the cluster; expose it with type: LoadBalancer, or an Ingress/Gateway
# that passes WebSockets and cookies (it need not be sticky itself: HAProxy's cookie decides).
apiVersion: v1
kind: Service
metadata:
  name: ism-front
  labels:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: front
spec:
  selector:
    app.kubernetes.io/name: ism-gi
    app.kubernetes.io/component: front
  ports:
    - name: http
      port: 80
      targetPort: http
