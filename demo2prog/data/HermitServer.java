// A warm HermiT for demo2prog's batch builds (demo2prog/reasoner_jvm.py).
//
// Starting a JVM and loading HermiT costs more than classifying a demonstration's
// knowledge base, so a build worker keeps one of these running and sends it the same
// command lines owlready2 would run with `java ... CommandLine ARGS`.
//
// Protocol, one request at a time: the request is one line on standard input, the
// CommandLine arguments separated by tabs. The answer on standard output is a header
// line "ok N" or "failed N" followed by N bytes of UTF-8: everything CommandLine printed
// on its standard output and error, and for "failed" the exception it threw, as the
// JVM would have printed it. End of input ends the server.
//
// A request "explain<TAB>FILE<TAB>CLASS" (CLASS an IRI, or "-") asks instead why the
// N-Triples file FILE is inconsistent (or why CLASS is unsatisfiable in it): the answer
// is a minimal set of its logical axioms that HermiT still finds inconsistent (CLASS
// unsatisfiable in), one axiom a line: Manchester syntax, a tab, the IRIs it mentions.

import java.io.BufferedReader;
import java.io.ByteArrayOutputStream;
import java.io.FileDescriptor;
import java.io.FileOutputStream;
import java.io.IOException;
import java.io.InputStreamReader;
import java.io.PrintStream;
import java.io.File;
import java.io.StringWriter;
import java.nio.charset.StandardCharsets;
import java.util.ArrayList;
import java.util.Comparator;
import java.util.HashSet;
import java.util.List;
import java.util.Set;

import org.semanticweb.HermiT.Configuration;
import org.semanticweb.HermiT.Reasoner;
import org.semanticweb.HermiT.cli.CommandLine;
import org.semanticweb.owlapi.apibinding.OWLManager;
import org.semanticweb.owlapi.model.IRI;
import org.semanticweb.owlapi.model.OWLAxiom;
import org.semanticweb.owlapi.model.OWLClass;
import org.semanticweb.owlapi.model.OWLEntity;
import org.semanticweb.owlapi.model.OWLOntology;
import org.semanticweb.owlapi.model.OWLOntologyManager;
import org.semanticweb.owlapi.util.SimpleShortFormProvider;
import uk.ac.manchester.cs.owl.owlapi.mansyntaxrenderer.ManchesterOWLSyntaxObjectRenderer;

public final class HermitServer {
    public static void main(String[] ignored) throws IOException {
        PrintStream answers = new PrintStream(new FileOutputStream(FileDescriptor.out), false, StandardCharsets.UTF_8);
        BufferedReader requests = new BufferedReader(new InputStreamReader(System.in, StandardCharsets.UTF_8));
        String request;
        while ((request = requests.readLine()) != null) {
            ByteArrayOutputStream printed = new ByteArrayOutputStream();
            String status = run(request.split("\t"), printed);
            byte[] body = printed.toByteArray();
            answers.print(status + " " + body.length + "\n");
            answers.write(body);
            answers.flush();
        }
    }

    private static String run(String[] arguments, ByteArrayOutputStream printed) {
        PrintStream standardOut = System.out, standardError = System.err;
        PrintStream capture = new PrintStream(printed, true, StandardCharsets.UTF_8);
        System.setOut(capture);
        System.setErr(capture);
        try {
            if (arguments.length == 3 && arguments[0].equals("explain")) {
                capture.print(Explanation.of(arguments[1], arguments[2]));
            } else {
                CommandLine.main(arguments);
            }
            return "ok";
        } catch (Throwable thrown) {
            capture.print("Exception in thread \"main\" ");
            thrown.printStackTrace(capture);
            return "failed";
        } finally {
            capture.flush();
            System.setOut(standardOut);
            System.setErr(standardError);
        }
    }
}

/** A minimal set of axioms that keeps an ontology inconsistent (or a class unsatisfiable):
 * QuickXplain (Junker, 2004) over the logical axioms, each test a fresh HermiT run. */
final class Explanation {
    private final OWLOntologyManager manager = OWLManager.createOWLOntologyManager();
    private final OWLClass unsatisfiable; // null: explain the inconsistency

    private Explanation(OWLClass unsatisfiable) {
        this.unsatisfiable = unsatisfiable;
    }

    static String of(String file, String classIri) throws Exception {
        OWLOntologyManager loader = OWLManager.createOWLOntologyManager();
        OWLOntology ontology = loader.loadOntologyFromOntologyDocument(new File(file));
        OWLClass target = classIri.equals("-") ? null : loader.getOWLDataFactory().getOWLClass(IRI.create(classIri));
        List<OWLAxiom> axioms = new ArrayList<>(ontology.getLogicalAxioms());
        axioms.sort(Comparator.comparing(OWLAxiom::toString)); // the same answer every run
        Explanation explanation = new Explanation(target);
        if (!explanation.holds(axioms)) {
            return ""; // nothing to explain
        }
        List<OWLAxiom> found = explanation.minimal(new ArrayList<>(), false, axioms);
        found.sort(Comparator.comparing(OWLAxiom::toString));
        StringBuilder answer = new StringBuilder();
        for (OWLAxiom axiom : found) {
            answer.append(render(axiom).replace('\t', ' ').replace('\n', ' ')).append('\t');
            List<String> iris = new ArrayList<>();
            for (OWLEntity entity : axiom.getSignature()) {
                iris.add(entity.getIRI().toString());
            }
            iris.sort(null);
            answer.append(String.join(" ", iris)).append('\n');
        }
        return answer.toString();
    }

    /** QuickXplain: the smallest conflict within `candidates`, given `background`. */
    private List<OWLAxiom> minimal(List<OWLAxiom> background, boolean backgroundGrew, List<OWLAxiom> candidates) throws Exception {
        if (backgroundGrew && holds(background)) {
            return new ArrayList<>();
        }
        if (candidates.size() == 1) {
            return new ArrayList<>(candidates);
        }
        List<OWLAxiom> first = candidates.subList(0, candidates.size() / 2);
        List<OWLAxiom> second = candidates.subList(candidates.size() / 2, candidates.size());
        List<OWLAxiom> fromSecond = minimal(union(background, first), true, second);
        List<OWLAxiom> fromFirst = minimal(union(background, fromSecond), !fromSecond.isEmpty(), first);
        return union(fromFirst, fromSecond);
    }

    private static List<OWLAxiom> union(List<OWLAxiom> a, List<OWLAxiom> b) {
        List<OWLAxiom> both = new ArrayList<>(a);
        both.addAll(b);
        return both;
    }

    /** Whether HermiT finds these axioms inconsistent (or the class unsatisfiable). */
    private boolean holds(List<OWLAxiom> axioms) throws Exception {
        OWLOntology ontology = manager.createOntology(new HashSet<>(axioms));
        Configuration configuration = new Configuration();
        configuration.ignoreUnsupportedDatatypes = true;
        configuration.throwInconsistentOntologyException = false;
        Reasoner reasoner = new Reasoner(configuration, ontology);
        try {
            if (!reasoner.isConsistent()) {
                return true;
            }
            return unsatisfiable != null && !reasoner.isSatisfiable(unsatisfiable);
        } finally {
            reasoner.dispose();
            manager.removeOntology(ontology);
        }
    }

    private static String render(OWLAxiom axiom) {
        StringWriter text = new StringWriter();
        axiom.accept(new ManchesterOWLSyntaxObjectRenderer(text, new SimpleShortFormProvider()));
        return text.toString();
    }
}
