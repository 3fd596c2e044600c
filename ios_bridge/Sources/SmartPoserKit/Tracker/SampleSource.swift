/// One stream of inputs into a `SmartPoserTracker`: the phone's Core Motion (`phone(_:)`), the watch link
/// (`watch(_:)`), Nearby Interaction (`uwb(_:)`), a recording (`recording(_:)`) or any `AsyncStream` of
/// `SampleInput`s (`init(name:stream:)`).
///
/// The tracker starts every source when its `poses` are read and takes each source's inputs in their order,
/// the sources side by side. When the consumer of `poses` goes away the tracker cancels the sources'
/// iteration, which ends their streams, and a source stops its device when its stream ends (Core Motion's
/// updates, the UWB session, the watch link's delivery).
public struct SampleSource: Sendable {
    /// Feeds one input into the tracker (waits while the tracker is busy).
    public typealias Deliver = @Sendable (SampleInput) async -> Void
    /// A started source: iterates its stream, delivering each input, until the stream ends or the task is cancelled.
    typealias Pump = @Sendable (_ deliver: Deliver) async -> Void

    /// For logs and diagnostics.
    public let name: String
    /// Starts the device (or opens the recording) and returns what iterates it.
    let start: @Sendable () -> Pump

    init(name: String, start: @escaping @Sendable () -> Pump) {
        self.name = name
        self.start = start
    }

    /// Any stream of inputs: `stream` is called once, when the tracker starts; the stream's end ends the source.
    public init(name: String, stream: @escaping @Sendable () -> AsyncStream<SampleInput>) {
        self.init(name: name, elements: stream) { $0 }
    }

    /// A stream of `Element`s, each made an input by `input`.
    static func mapping<Element: Sendable>(name: String, _ stream: @escaping @Sendable () -> AsyncStream<Element>,
                                           _ input: @escaping @Sendable (Element) -> SampleInput) -> SampleSource {
        SampleSource(name: name, elements: stream, input)
    }

    private init<Element: Sendable>(name: String, elements stream: @escaping @Sendable () -> AsyncStream<Element>,
                                    _ input: @escaping @Sendable (Element) -> SampleInput) {
        self.init(name: name) {
            let elements = stream()
            return { deliver in
                for await e in elements {
                    if Task.isCancelled { break }
                    await deliver(input(e))
                }
            }
        }
    }

    /// Recorded events (a session log, the conformance fixture), fed in order, each with its own phase; the
    /// source ends after the last one.
    public static func recording(_ events: [SampleEvent], name: String = "recording") -> SampleSource {
        replay(events.map(SampleInput.event), name: name)
    }

    /// Inputs fed in order; the source ends after the last one.
    public static func replay(_ inputs: [SampleInput], name: String = "replay") -> SampleSource {
        SampleSource(name: name) {
            { deliver in
                for input in inputs {
                    if Task.isCancelled { break }
                    await deliver(input)
                }
            }
        }
    }
}
